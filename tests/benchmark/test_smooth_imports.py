"""`bench smooth` as a whole command loads only what smoothing needs: never torch (issue 13), and the
nonlinear smoother not dynamax / TFP either (1.2 s; issue 15: dynamax is the tests' reference only)."""

import os
import subprocess
import sys

# Packages a smoothing run has no use for; torch alone costs seconds to import.
NOT_FOR_SMOOTHING = (
    "torch,torchvision,lightning,timm,kornia,mlflow,matplotlib,cv2,sklearn,dynamax,tensorflow_probability"
)

WRAPPER = """
import os, sys
from benchmark.commands.cli import main
main(sys.argv[1:])
loaded = {m.split(".")[0] for m in sys.modules} & set(os.environ["WATCH"].split(","))
print("LOADED", sorted(loaded))
"""


def watched_imports(args: list[str]) -> str:
    proc = subprocess.run(
        [sys.executable, "-c", WRAPPER, *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "WATCH": NOT_FOR_SMOOTHING},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout.splitlines()[-1]


def test_bench_smooth_never_imports_torch(tmp_path, sample_data):
    src = sample_data / "ensembles" / "mirror-mouse-separate"
    args = [
        "smooth",
        f"input_dir={src}",
        "views=[top,bot]",
        f"out_dir={tmp_path}",
        "postprocess=eks_linear",
        "postprocess.inflate=false",
        "postprocess.smooth_param=20.0",
        "jax_cache_dir=null",
    ]
    assert watched_imports(args) == "LOADED []"


def test_nonlinear_bench_smooth_imports_neither_torch_nor_dynamax(tmp_path):
    from benchmark.compare_eks import write_case

    inputs, views, calibration, _ = write_case("heldout-rig", tmp_path / "case", n_frames=80)
    args = ["smooth", f"input_dir={inputs}", f"views=[{','.join(views)}]", f"out_dir={tmp_path / 'out'}"]
    args += ["postprocess=eks_nonlinear", f"calibration={calibration}", "postprocess.smooth_param=1e-4"]
    args += ["jax_cache_dir=null"]
    assert watched_imports(args) == "LOADED []"
