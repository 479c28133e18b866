"""`bench perf`: speed benchmarks. `suite` holds the post-processing and triangulation benchmarks and the
table they print, `networks` the training-step and prediction timings, `device` the accelerator throughput
check."""
