# PCA variance explained by latent dimension, per dataset (Appendix figure "Multi-view observations
# are low-dimensional"). No network. `dataset=<name>` on the command line limits it to that dataset.
name: latent_dim
kind: latent_dim
datasets: [synth-mouse, synth-fly, synth-chickadee]
