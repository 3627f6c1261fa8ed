"""The sim fitted to a rig's trials: each trial's commands replayed in the sim, the recipe's
[sim.physics] fitted to what was measured (mujoco.sysid's least squares for what the MuJoCo
model holds, Optuna's CMA-ES for the gel model), with intervals, on objects held out; reads
datasets and recipes, runs only the sim rig, writes a fit folder."""
