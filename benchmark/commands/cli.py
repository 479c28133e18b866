"""`bench`: the suite's command line. Each verb composes a Hydra config and hands it to one function.

    bench list                                   registered names, grouped by kind
    bench data make dataset=<name> [seed=0] [--force]
                                                 generate a synthetic dataset under data_root
    bench data show dataset=<name>               load a dataset and print its summary
    bench train method=<name> [dataset=...] [profile=smoke|cpu|paper] [seeds=[0,1,2]]
                                                 train a network method, predict labeled frames and videos
    bench pretrain [profile=cpu] [backbone=...] [pretrain.objective=supervised|mae]
                                                 pretrain the profile's small ViT on a rendered corpus (cached)
    bench boxes dataset=<cropped> method=<name> [seed=0] [profile=...]
                                                 a finished run's top-down error on validation rows per box side
    bench run ablation=<name> [profile=...] [dataset=...] [--multirun ...]
                                                 one paper figure's ablation end to end (MLflow, tables, figure)
    bench figures [ablation=<name>] [results_dir=results]
                                                 re-render figures and summary tables from logged tables only
    bench smooth input_dir=... views=[...] postprocess=<name> out_dir=...
                                                 post-process ensemble prediction CSVs
    bench compare-eks out_dir=... (input_dir=... views=[...] [calibration=...] [truth=...] | case=<name>)
                                                 this suite's EKS beside the published EKS package, scored
    bench convert input=<file|folder> out_dir=... [format=auto|slp|sleap_h5|dlc|dannce|anipose] [views=[...]]
                                                 a SLEAP / DeepLabCut / DANNCE session in the suite's layout
    bench perf                                   speed benchmarks

Every verb accepts `data_root=` and `results_dir=` and any other `key=value` Hydra override.

A mistake in what was given (a file, a key, a value) prints one line, `bench <verb>: <file or key>: <reason>`,
and exits with status 2; `--debug` (anywhere) or `HYDRA_FULL_ERROR=1` shows the traceback instead.
"""

from __future__ import annotations

import difflib
import importlib
import os
import sys

from benchmark.commands.choices import CHOICES, check_choices
from benchmark.commands.data import main as data_main
from benchmark.commands.list import main as list_main
from benchmark.core.config import compose, quiet_dependencies
from methods.errors import BenchUserError

# verb -> (root config, "module:function"); the config group folders are the registry
VERBS = {
    "train": ("train", "benchmark.commands.train:main"),
    "pretrain": ("train", "benchmark.commands.pretrain:main"),
    "boxes": ("train", "benchmark.commands.boxes:main"),
    "figures": ("figures", "benchmark.commands.figures:main"),
    "smooth": ("smooth", "benchmark.commands.smooth:main"),
    "perf": ("perf", "benchmark.commands.perf:main"),
    "compare-eks": ("compare_eks", "benchmark.commands.compare_eks:main"),
    "convert": ("convert", "benchmark.commands.convert:main"),
}

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


class UserErrorExit(SystemExit):
    """Exit status 2 after the one-line message went to stderr; ``str()`` is the message (for callers)."""

    def __init__(self, message: str):
        super().__init__(2)
        self.message = message

    def __str__(self) -> str:
        return self.message


def debug_requested(argv: list[str]) -> bool:
    """``--debug`` anywhere in argv, or ``HYDRA_FULL_ERROR=1``: show tracebacks, do not shorten errors."""
    return "--debug" in argv or os.environ.get("HYDRA_FULL_ERROR") == "1"


def _one_line(text: str) -> str:
    return " ".join(line.strip() for line in str(text).splitlines() if line.strip())


def _omegaconf_reason(err: Exception) -> str:
    """An OmegaConf error's reason without its ``full_key:`` / ``object_type=`` detail lines."""
    text = str(getattr(err, "msg", None) or err)
    return _one_line(text.split("\n    full_key:")[0])


def _unknown_key(override_key: str, err: Exception) -> str:
    """``unknown key 'train.iteration'; did you mean 'train.iterations'?`` from the OmegaConf error that
    refused it (it carries the node the key was looked up in)."""
    full_key, key, parent = str(err.full_key or override_key), str(err.key or ""), err.parent_node
    prefix = full_key[: len(full_key) - len(key)]
    rest = override_key[len(full_key) :] if override_key.startswith(full_key) else ""
    names = [str(k) for k in parent.keys()] if parent is not None and hasattr(parent, "keys") else []
    close = difflib.get_close_matches(key, names, n=1, cutoff=0.6)
    inside = full_key.startswith(override_key + ".")  # a key of the value given: key={a: 1}
    named = f"unknown key {full_key!r} in the value of {override_key!r}" if inside else f"unknown key {override_key!r}"
    if close:
        return f"{named}; did you mean {prefix + close[0] + rest!r}?"
    where = f"keys of {prefix[:-1]}" if prefix else "top-level keys"
    listed = f"{where}: {', '.join(names) if names else 'none'}"
    return f"{named} ({listed}; a new key takes a leading +: +{full_key}=...)" if inside else f"{named} ({listed})"


def _composition_message(err: Exception) -> str:
    # lazy: OmegaConf, only to word an error; `bench --help` and `bench list` never load it
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

    text, cause = str(err), err.__cause__
    first = text.splitlines()[0] if text else type(err).__name__
    if first.startswith("Could not override '") and isinstance(cause, (ConfigAttributeError, ConfigKeyError)):
        return _unknown_key(first.split("'")[1], cause)
    override = first.removeprefix("Error merging override ").strip() if first.startswith("Error merging") else None
    if isinstance(cause, OmegaConfBaseException):
        reason = _omegaconf_reason(cause)
        return f"{override}: {reason}" if override else f"{_one_line(text)}: {reason}"
    return _one_line(text) + (f": {_one_line(str(cause))}" if cause is not None else "")


def _parse_message(err: Exception, args: list[str]) -> str:
    """Name the override Hydra could not parse (its message does not)."""
    # lazy: Hydra, only to word an error; `bench --help` and `bench list` never load it
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    for arg in args:
        try:
            parser.parse_override(arg)
        except Exception as bad:  # any parse failure names this argument
            return f"{arg}: {_one_line(str(bad)).split(' See https://')[0]} (Hydra override syntax: key=value)"
    return _one_line(str(err))


def _missing_config_message(err: Exception) -> str:
    lines = [line.strip() for line in str(err).splitlines()]
    options, inside = [], False
    for line in lines:
        if line.startswith("Available options"):
            inside = True
        elif line.startswith("Config search path"):
            break
        elif inside and line:
            options.append(line)
    return lines[0] + (f"; available: {', '.join(options)}" if options else "")


def user_error_message(err: BaseException, args: list[str]) -> str | None:
    """The one-line message of an error the user caused and can fix, or None for a bug (keep the traceback).

    User errors: `methods.errors.BenchUserError` and its subclasses (label CSVs, prediction files,
    calibration, datasets, post-processor settings), the networks' `CalibrationRequired` and
    `BackboneWeightsError`, Hydra's composition, override-syntax and missing-config errors, OmegaConf's
    validation, missing-value and interpolation errors, and `SystemExit` with a message.
    """
    # lazy: Hydra and OmegaConf, only to word an error; `bench --help` and `bench list` never load them
    from hydra.errors import (
        ConfigCompositionException,
        InstantiationException,
        MissingConfigException,
        OverrideParseException,
    )
    from omegaconf.errors import InterpolationResolutionError, MissingMandatoryValue, ValidationError

    if isinstance(err, SystemExit):
        return _one_line(err.code) if isinstance(err.code, str) and err.code.strip() else None
    if isinstance(err, InstantiationException) and err.__cause__ is not None:
        return user_error_message(err.__cause__, args)  # a factory that refused its settings
    if isinstance(err, BenchUserError):
        return _one_line(str(err))
    if isinstance(err, MissingConfigException):
        return _missing_config_message(err)
    if isinstance(err, OverrideParseException):
        return _parse_message(err, args)
    if isinstance(err, ConfigCompositionException):
        return _composition_message(err)
    if isinstance(err, (ValidationError, MissingMandatoryValue, InterpolationResolutionError)):
        full_key = getattr(err, "full_key", None)
        reason = _omegaconf_reason(err)
        return f"{full_key}: {reason}" if full_key and str(full_key) not in reason else reason
    return None


def main(argv: list[str] | None = None) -> None:
    """`bench <verb> ...`. A user error (`user_error_message`) ends as one line on stderr and exit status 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if os.environ.get("MVPOSE_DDP_JOB"):  # `methods.networks.training.DDP_JOB_ENV` (checked before torch loads)
        # lazy: only a DDP rank's training loads methods.networks (torch, Lightning)
        from methods.networks.training import ddp_child_job, run_ddp_child

        job = ddp_child_job()
        if job is not None:  # a DDP rank that Lightning started by re-running this command: only its training
            quiet_dependencies()
            run_ddp_child(job)
            return
    debug = debug_requested(argv)
    argv = [a for a in argv if a != "--debug"]
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(__doc__)
        return
    quiet_dependencies()  # Lightning's tips and dependencies' deprecation warnings; the suite's own stay
    try:
        _dispatch(argv[0], argv[1:], debug)
    except BrokenPipeError:  # `bench list | head`: the reader left; nothing to report
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(0) from None
    except KeyboardInterrupt:  # Ctrl-C: the commands write through staging folders, so nothing is half-written
        if debug:
            raise
        print(f"bench {argv[0]}: interrupted; {_interrupted_note(argv)}", file=sys.stderr)
        raise SystemExit(130) from None
    except BaseException as err:
        message = None if debug else user_error_message(err, argv[1:])
        if message is None:
            raise
        print(f"bench {argv[0]}: {message}", file=sys.stderr)
        raise UserErrorExit(message) from None


def _interrupted_note(argv: list[str]) -> str:
    """What an interrupted command left: `bench smooth` nothing in its out_dir; network runs their finished runs."""
    given = dict(a.split("=", 1) for a in argv[1:] if "=" in a)
    if argv[0] == "smooth":
        return f"nothing written to {given.get('out_dir', 'out_dir')}"
    if argv[0] in ("run", "train", "pretrain"):
        return "finished runs are kept (and reused by the next command); the unfinished one is not"
    return "nothing more done"


class _HoldJobErrorLine:
    """stderr, less the line Hydra writes before re-raising a failed job ("Error executing job with
    overrides: [...]"): a user error is then one line; `_run` writes the held line back for a bug."""

    PREFIX = "Error executing job with overrides:"

    def __init__(self, stream):
        self.stream, self.held = stream, ""

    def write(self, text: str) -> int:
        if text.startswith(self.PREFIX):
            self.held += text
            return len(text)
        return self.stream.write(text)

    def __getattr__(self, name: str):  # flush, isatty, fileno, encoding, ...: the real stream's
        return getattr(self.stream, name)


def _run(args: list[str], debug: bool) -> None:
    """`bench run`: the Hydra app, told to raise what fails (HYDRA_FULL_ERROR) so `main` reports it."""
    check_choices(args, CHOICES["run"])
    # lazy: Hydra: `bench run` is a Hydra app, and the other verbs start without it
    from benchmark.commands.run import cli

    previous, stderr = os.environ.get("HYDRA_FULL_ERROR"), sys.stderr
    os.environ["HYDRA_FULL_ERROR"] = "1"
    sys.stderr = held = _HoldJobErrorLine(stderr)
    try:
        cli(args)
    except BaseException as err:
        if held.held and (debug or user_error_message(err, args) is None):
            stderr.write(held.held)  # a traceback follows: keep Hydra's note of which job failed
        raise
    finally:
        sys.stderr = stderr
        if previous is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = previous


def _dispatch(verb: str, args: list[str], debug: bool = False) -> None:
    if verb == "list":
        list_main(args)
    elif verb == "data":
        data_main(args)
    elif verb == "run":
        _run(args, debug)
    elif verb in VERBS:
        config_name, target = VERBS[verb]
        module_name, function = target.split(":")
        if any(a in ("-h", "--help") for a in args):  # the verb's own page: its module's docstring
            print(importlib.import_module(module_name).__doc__)
            return
        check_choices(args, CHOICES[verb])
        cfg = compose(config_name, args)
        # lazy: the dataset schema brings OmegaConf and the loaders (numpy); `bench --help` and `bench list` skip it
        from benchmark.commands.checks import check_composed

        check_composed(cfg)  # a bad folder setting or dataset key: one line, now
        getattr(importlib.import_module(module_name), function)(cfg)
    else:
        raise SystemExit(f"unknown verb {verb!r}; verbs: list, data, run, {', '.join(VERBS)}")


if __name__ == "__main__":
    main()
