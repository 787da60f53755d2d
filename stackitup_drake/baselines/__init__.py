"""Baselines of the paper's evaluation (appendix D).

* :mod:`stackitup_drake.baselines.e2e`: the end-to-end diffusion baseline, one transformer denoiser of all the
  drawn blocks' 3D centroids conditioned on the sketch image, with no relation graph and no hidden supports.
"""

from stackitup_drake.baselines.e2e import E2EBuild, E2EModel, build_e2e, predict_structure, train_e2e

__all__ = ["E2EBuild", "E2EModel", "build_e2e", "predict_structure", "train_e2e"]
