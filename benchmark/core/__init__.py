"""The harness's bottom layer, imported by every other part and importing none of them: composing configs and
the registry (`config`), their typed defaults (`schema`), MLflow tracking and run keys (`tracking`), code
digests (`code_digest`), folder settings (`path_settings`) and the progress lines of long commands
(`progress`)."""
