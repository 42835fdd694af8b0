"""Tests of mgbt.sim.physics (the MuJoCo world, execution, episodes)."""
