# `bench perf`: speed benchmarks in one process, printed as one table (and <results_dir>/perf/perf.csv).
#   bench perf [benchmarks=[linear_mirror_mouse,pairwise_triangulation]] [repeats=3]
benchmarks: [linear_mirror_mouse, smooth_command, nonlinear_synthetic, linear_long, pairwise_triangulation, anipose_fit, networks, package_speedup]
repeats: 3                         # timed calls after the first (compiling) one; the median is reported
nonlinear_frames: 1000
long_frames: [7500, 15000, 30000]  # linear EKS session lengths (growth with frames)
long_full_fit: true                # also time the 30,000-frame case with s fitted on all frames
seed: 0
extreme_frames: 500               # package_speedup: frames of the telephoto nonlinear case
network_sizes: [cpu]              # add paper-2x128x256, paper-6x256x256 for the paper's sizes (minutes on a CPU)
network_threads: 1                 # torch CPU threads for the network timings (1: stable on a shared machine)
device: cpu                        # device_throughput: cuda (paper sizes, bf16) or cpu (a tiny size, same code path)

data_root: datasets
results_dir: results
sample_data: ${repo_root:}/benchmark/sample_data   # real sample data shipped with the package
