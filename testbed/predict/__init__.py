"""Trajectory prediction: the paper's simplified UAV model and the particle filter.

Plain functions over numpy arrays: no JSBSim, no Rerun.

- model.py: ModelParams (+ load_params), ProcessNoise (+ GustCalibration), ParticleVehicle,
  ParticleState, the exact lag steps;
- propagate.py: FleetPropagator, all vehicles' particles in one float32 array, and
  PropagatorCache, propagators reused by value; its numpy engine is the reference of
- kernel.py (the model steps compiled by numba; compiled.py packs its arrays and runs it) and
  trig32.py (float32 sin/cos/atan/asin that a compiled loop vectorises);
- stacked_guidance.py: StackedGuidance, the shared guidance law over stacked paths in float32;
- wind.py: each particle's wind and Gauss-Markov gust per model step;
- filter.py: ParticleFilter, predict_horizon_batch (under speed hold or the schedule law);
- prediction.py: Prediction (3-D, along-, cross-track and vertical spreads), set_statistics;
  its numpy order statistics are the reference of order_stats.py (compiled, the same bits);
- threads.py: numba's threading layer for the parallel loops (fork-safe);
- resample.py: systematic / stratified / residual resampling from a Generator;
- identify.py: least-squares fit of ModelParams to step responses, model.toml writer.

See docs/predictor.md.
"""
