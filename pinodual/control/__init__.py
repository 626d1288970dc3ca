"""Control: kinematic state, tasks, gain providers, the priority stack and the integrator."""
