"""`bench pretrain` and `backbone.weights=bench-pretrain`: built once and reused by its key, refused with one
line when asked for something it cannot make, and loaded by the runs that ask for it."""

from __future__ import annotations

import json
import os

import pytest
import torch
from safetensors.torch import load_file

from benchmark.commands.cli import main
from benchmark.core.config import compose
from benchmark.network_run.pretrain import BENCH_PRETRAIN, PretrainRequest, pretrained_dir, resolve_backbone
from benchmark.network_run.shared import backbone_tag, run_backbone

SMOKE = ["profile=smoke", "pretrain.datasets=[synth-fly,synth-mouse]"]


def _cfg(tmp_path, *extra):
    return compose("train", [*SMOKE, f"results_dir={tmp_path}", *extra])


def _req(tmp_path, *extra) -> PretrainRequest:
    return PretrainRequest.from_config(_cfg(tmp_path, *extra))


def test_built_once_then_reused_and_keyed_by_what_made_it(tmp_path, capsys):
    main(["pretrain", *SMOKE, f"results_dir={tmp_path}"])
    out = capsys.readouterr().out
    weights = pretrained_dir(_req(tmp_path)) / "backbone.safetensors"
    assert weights.is_file() and "steps in" in out
    provenance = json.loads((weights.parent / "provenance.json").read_text())
    assert [c["name"] for c in provenance["corpora"]] == ["synth-fly@seed1000", "synth-mouse@seed1000"]
    assert provenance["corpora"][0]["images"] == 8 * 6 and provenance["pretrain"]["iterations"] == 4
    assert provenance["key"] in weights.parent.name
    stamp = weights.stat().st_mtime_ns
    main(["pretrain", *SMOKE, f"results_dir={tmp_path}"])
    assert "steps in" not in capsys.readouterr().out and weights.stat().st_mtime_ns == stamp  # reused
    assert pretrained_dir(_req(tmp_path, "pretrain.iterations=5")) != weights.parent
    assert pretrained_dir(_req(tmp_path, "pretrain.seeds=[1001]")) != weights.parent
    assert pretrained_dir(_req(tmp_path, "pretrain.objective=mae")) != weights.parent
    assert pretrained_dir(_req(tmp_path, "pretrain.cache_dir=/elsewhere")).name == weights.parent.name

    # a run asking for it loads exactly this file (a synth-chickadee run: the corpus holds no chickadee)
    cfg = _cfg(tmp_path, "backbone.pretrained=true", f"backbone.weights={BENCH_PRETRAIN}", "dataset=synth-chickadee")
    resolved = resolve_backbone(PretrainRequest.from_config(cfg), dict(cfg.backbone))
    assert resolved["weights"] == str(weights)
    from methods.networks.backbones import build_backbone

    state = build_backbone(resolved, (32, 32)).model.state_dict()
    for key, value in load_file(str(weights)).items():
        torch.testing.assert_close(state[key], value)
    assert backbone_tag(cfg) == "-pretrain-supervised"
    # the random-init arm and non-ViT models never load it
    assert (
        resolve_backbone(PretrainRequest.from_config(cfg), {**dict(cfg.backbone), "pretrained": False})["weights"]
        is None
    )
    resnet = resolve_backbone(PretrainRequest.from_config(cfg), {**dict(cfg.backbone), "name": "resnet50"})
    assert resnet["weights"] is None and resnet["pretrained"] is False
    assert backbone_tag(_cfg(tmp_path, "backbone.pretrained=false")) == "-random"


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("pretrain.seeds=[0]", "pretrain.seeds: 0 is a benchmark dataset seed"),
        ("pretrain.objective=simclr", "pretrain.objective: 'simclr' is not one of"),
        ("backbone.name=resnet50", "backbone.name: 'resnet50' is not a timm VisionTransformer"),
        ("pretrain.datasets=[mirror-mouse-example]", "pretrain.datasets: 'mirror-mouse-example' is not a synthetic"),
        ("pretrain.multiview_fraction=2", "pretrain.multiview_fraction must be in [0, 1], got 2.0"),
        ("pretrain.mask_ratio=1.5", "pretrain.mask_ratio must be in (0, 1), got 1.5"),
    ],
)
def test_what_it_cannot_make_is_one_line_and_exit_2(tmp_path, capsys, override, needle):
    with pytest.raises(SystemExit) as exit_info:
        main(["pretrain", *SMOKE, f"results_dir={tmp_path}", override])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    assert not (tmp_path / "pretrained").exists() or not any((tmp_path / "pretrained").glob("*/backbone.safetensors"))


def test_run_folder_names_the_backbone_the_run_builds(tmp_path):
    """A method that fixes its backbone (resnet50) is filed under that backbone, at the init it gets: random
    where the profile asks for `bench pretrain`'s ViT weights; ViT methods keep the profile's backbone."""
    from benchmark.network_run.shared import run_dir_for

    asked = ("backbone.pretrained=true", f"backbone.weights={BENCH_PRETRAIN}")
    resnet = _cfg(tmp_path, "method=resnet50", *asked)
    assert run_dir_for(resnet, "resnet50", 0).parts[-3] == "resnet50-random"
    hub = _cfg(tmp_path, "method=resnet50", "backbone.pretrained=true", "backbone.weights=null")
    assert run_dir_for(hub, "resnet50", 0).parts[-3] == "resnet50"
    vit = _cfg(tmp_path, "method=svt", *asked)
    assert run_dir_for(vit, "svt", 0).parts[-3] == f"{vit.backbone.name}-pretrain-supervised"


def test_leave_target_out_drops_the_runs_own_animal_and_provenance_says_what_was_seen(tmp_path, capsys):
    """The leave_target_out corpus of a synth-fly run is the listed corpus less synth-fly: the same file as
    asking for that corpus by name. Its provenance names the presets, seeds, labels used and how many labeled
    instants and views; MAE's says no labels."""
    from benchmark.network_run.pretrain import corpus_datasets

    lto = _req(tmp_path, "pretrain.leave_out_target=true")
    assert corpus_datasets(lto) == ["synth-mouse"]
    assert pretrained_dir(lto) == pretrained_dir(_req(tmp_path, "pretrain.datasets=[synth-mouse]"))
    assert corpus_datasets(_req(tmp_path, "pretrain.leave_out_target=true", "dataset=synth-chickadee")) == [
        "synth-fly",
        "synth-mouse",
    ]
    main(["pretrain", *SMOKE, f"results_dir={tmp_path}", "pretrain.leave_out_target=true"])
    corpus = json.loads((pretrained_dir(lto) / "provenance.json").read_text())["corpus"]
    assert corpus["presets"] == ["mouse"] and corpus["seeds"] == [1000] and corpus["left_out"] == "fly"
    assert corpus["labels_used"] is True and corpus["labeled_presets"] == ["mouse"]
    assert (corpus["labeled_instants"], corpus["labeled_views"]) == (8, 16)  # 8 instants x 2 views
    main(["pretrain", *SMOKE, f"results_dir={tmp_path}", "pretrain.objective=mae"])
    mae = json.loads((pretrained_dir(_req(tmp_path, "pretrain.objective=mae")) / "provenance.json").read_text())
    assert mae["corpus"]["presets"] == ["fly", "mouse"] and mae["corpus"]["labels_used"] is False
    assert (mae["corpus"]["labeled_presets"], mae["corpus"]["labeled_instants"]) == ([], 0)
    with pytest.raises(SystemExit) as exit_info:  # every corpus dataset is the target's animal
        main(["pretrain", "profile=smoke", f"results_dir={tmp_path}", "pretrain.datasets=[synth-fly]",
              "pretrain.leave_out_target=true"])  # fmt: skip
    assert exit_info.value.code == 2 and "leaves no corpus" in capsys.readouterr().err


def test_an_in_domain_backbone_stops_bench_train_unless_allowed_and_then_marks_every_row(tmp_path, capsys):
    """A synth-mouse run on a backbone whose corpus holds synth-mouse labels stops with one line, before any
    data or store is made; with backbone.allow_in_domain=true it runs and every table row says in_domain.
    The same corpus pretrained with MAE (no labels) is not in domain."""
    import pandas as pd

    from benchmark.network_run.pretrain import check_in_domain

    results, data = tmp_path / "results", tmp_path / "data"
    common = [*SMOKE, f"results_dir={results}", f"data_root={data}", "dataset=synth-mouse",
              "backbone.pretrained=true", f"backbone.weights={BENCH_PRETRAIN}", "predict.videos=false"]  # fmt: skip
    with pytest.raises(SystemExit) as exit_info:
        main(["train", *common, "method=svt"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count("\n") == 1
    assert "'mouse'" in err and "backbone.allow_in_domain=true" in err and "synth-mouse" in err
    assert not results.exists() and not data.exists()  # nothing made
    main(["run", *common, "ablation=mvt", "ablation.methods=[svt]", "backbone.allow_in_domain=true"])
    table = pd.read_csv(results / "tables" / "mvt" / "metrics.csv")
    assert len(table) and table["in_domain"].all()
    common.append("method=svt")
    weights = pretrained_dir(PretrainRequest.from_config(compose("train", common))) / "backbone.safetensors"
    assert check_in_domain(compose("train", common).dataset, weights, allow=True) is True
    with pytest.raises(Exception, match="labels of 'mouse'"):
        check_in_domain(compose("train", common).dataset, weights, allow=False)
    mae = compose("train", [*common, "pretrain.objective=mae"])
    from benchmark.network_run.pretrain import check_run_backbone

    check_run_backbone(PretrainRequest.from_config(mae), run_backbone(mae))  # no labels: not in domain, nothing raised
    # every file the suite wrote has one mode (0644 less the umask), the weights too: a lab's colleagues can read
    # them from a shared results folder (safetensors alone writes 0600; issue 36)
    umask = os.umask(0)
    os.umask(umask)
    modes = {p.relative_to(results): p.stat().st_mode & 0o777 for p in results.rglob("*") if p.is_file()}
    assert weights in {results / p for p in modes}
    odd = {str(p): oct(m) for p, m in modes.items() if m != 0o644 & ~umask}
    assert not odd, odd


def test_a_shipped_backbone_is_used_as_it_is_and_a_stale_one_is_rebuilt_saying_why(tmp_path, monkeypatch, capsys):
    """`bench pretrain pretrain.ship=true` copies the file into the package folder; a run whose key the package
    holds pretrains nothing; when the request changes (here the schedule), the run says what differs from the
    shipped file and pretrains its own."""
    import benchmark.network_run.pretrain as pretrain_module

    shipped = tmp_path / "package"
    monkeypatch.setattr(pretrain_module, "SHIPPED_DIR", shipped)
    main(["pretrain", *SMOKE, f"results_dir={tmp_path / 'a'}", "pretrain.ship=true"])
    name = pretrained_dir(_req(tmp_path / "a")).name
    assert (shipped / name / "backbone.safetensors").is_file() and (shipped / name / "provenance.json").is_file()
    assert "shipped:" in capsys.readouterr().out

    def refuse(*args, **kwargs):
        raise AssertionError("pretrained although the package ships this backbone")

    monkeypatch.setattr("methods.networks.pretrain.pretrain_backbone", refuse)
    fresh = _req(tmp_path / "b")  # an empty results folder: only the package has it
    assert pretrain_module.ensure_pretrained(fresh) == shipped / name / "backbone.safetensors"
    monkeypatch.undo()
    monkeypatch.setattr(pretrain_module, "SHIPPED_DIR", shipped)
    stale = _req(tmp_path / "b", "pretrain.iterations=5")
    weights = pretrain_module.ensure_pretrained(stale)
    out = capsys.readouterr().out
    assert f"the shipped backbone {name} was made by another request (it differs in: pretrain)" in out
    assert weights.parent.parent == tmp_path / "b" / "pretrained" and weights.is_file()
    main(["pretrain", *SMOKE, f"results_dir={tmp_path / 'b'}", "pretrain.iterations=5", "pretrain.ship=true"])
    assert [p.name for p in shipped.iterdir()] == [weights.parent.name]  # the stale copy replaced
