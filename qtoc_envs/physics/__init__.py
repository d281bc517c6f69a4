"""Pure, batched physics: parameters, inverter, plant models and the integrator."""
