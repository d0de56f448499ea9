"""Plants: the simulated Quanser 2 DOF helicopter and the contract every plant meets."""
