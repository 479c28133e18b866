"""The door: `cli` parses `bench <verb> ...`, turns a user's mistake into one line and exit status 2, and
dispatches to one module per verb here (`cli.VERBS`). A verb's module composes its config and calls the
library below; it holds no numerical code of its own."""
