# Data scaling (Appendix "Data scaling"): SVT, MVT and MVT++ at 100, 200 and 400 labeled frames.
name: data_scaling
kind: networks
methods: [svt, mvt, mvt_pp]
n_train: [100, 200, all]   # all: the whole train split (the paper: 400; synth-*: 380 at the default sizes)
