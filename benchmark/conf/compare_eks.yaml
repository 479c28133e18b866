# `bench compare-eks`: this suite's EKS beside the published EKS package (4.6.2, its own venv built by
# scripts/peer-eks.sh) on the same prediction CSVs, scored against ground truth where given.
#   bench compare-eks input_dir=<dir> views=[cam0,cam1] out_dir=<dir> [calibration=<toml>] [truth=<dir>]
#   bench compare-eks case=tune out_dir=<dir>      (a synthetic case of benchmark/synthetic/ensembles.py)
input_dir: null
views: null
out_dir: ???
calibration: null         # Anipose calibration TOML: adds the nonlinear EKS
truth: null               # folder of <view>.csv true positions (likelihood 1 visible, 0 occluded)
case: null                # a name of benchmark.synthetic.ensembles.CASES, written under out_dir first
n_frames: 600             # frames of a case
cold: true                # time this suite's commands on an empty compile cache first (time_cold_s)
rules: [paper]            # s rules run beside the default one (`postprocess.s_rule`); []: the default only

data_root: datasets
results_dir: results
sample_data: ${repo_root:}/benchmark/sample_data
