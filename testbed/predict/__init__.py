"""Trajectory prediction: the paper's simplified UAV model and the particle filter.

Plain functions over numpy arrays: no JSBSim, no Rerun.

- model.py: ModelParams (+ load_params), ProcessNoise (+ GustCalibration), ParticleVehicle,
  ParticleState, the exact lag steps;
- propagate.py: FleetPropagator, all vehicles' particles in one float32 array, and
  PropagatorCache, propagators reused by value;
- stacked_guidance.py: StackedGuidance, the shared guidance law over stacked paths in float32;
- filter.py: ParticleFilter, Prediction, predict_horizon_batch;
- resample.py: systematic / stratified / residual resampling from a Generator;
- identify.py: least-squares fit of ModelParams to step responses, model.toml writer.

See docs/predictor.md.
"""
