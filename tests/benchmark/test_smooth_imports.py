"""`bench smooth` as a whole command loads only what smoothing needs: never torch (issue 13)."""

import os
import subprocess
import sys

# Packages a smoothing run has no use for; torch alone costs seconds to import.
NOT_FOR_SMOOTHING = "torch,torchvision,lightning,timm,kornia,mlflow,matplotlib,cv2,sklearn"

WRAPPER = """
import os, sys
from benchmark.cli import main
main(sys.argv[1:])
loaded = {m.split(".")[0] for m in sys.modules} & set(os.environ["WATCH"].split(","))
print("LOADED", sorted(loaded))
"""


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
    proc = subprocess.run(
        [sys.executable, "-c", WRAPPER, *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "WATCH": NOT_FOR_SMOOTHING},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "LOADED []" in proc.stdout, proc.stdout.splitlines()[-1:]
