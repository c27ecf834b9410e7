"""The closed loop's hot loop: RK4 steps of plant, nominal model, law and actuators."""
