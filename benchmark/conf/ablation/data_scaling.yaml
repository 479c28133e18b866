# Data scaling (Appendix "Data scaling"): SVT, MVT and MVT++ at 100, 200 and 400 labeled frames (the paper),
# and 50 here (issue 33: at 50 labels every network must still beat the mean pose by 2x).
name: data_scaling
kind: networks
methods: [svt, mvt, mvt_pp]
n_train: [50, 100, 200, all]   # all: the whole train split (the paper: 400; synth-*: 380 at the default sizes)
size_claims: true  # claims.csv also pairs each method's consecutive sizes by seed (larger - smaller; benchmark.ablations.scaling)
