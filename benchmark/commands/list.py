"""`bench list`: the registered datasets, methods, backbones, post-processors and ablations (the config group
folders under `benchmark/conf/`), one name a line, then the formats `bench convert` reads."""

from __future__ import annotations

from benchmark.core.config import REGISTRY_GROUPS, registered


def main(args: list[str]) -> None:
    """`bench list`: the registered names, grouped by kind, then the convert formats."""
    if args:
        raise SystemExit(f"takes no arguments, got {args}")
    for kind, group in REGISTRY_GROUPS.items():
        names = registered(group)
        if names:
            print(f"{kind}:")
            for name in names:
                print(f"  {name}")
    # lazy: benchmark.convert brings pandas and jaxtyping; the CLI imports this module at start
    from benchmark.convert import FORMATS

    print("convert formats (bench convert format=...):")
    for name in FORMATS:
        print(f"  {name}")
