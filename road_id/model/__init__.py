"""The physical models: the 7-DOF car, ISO 8608 roads, simulation, response, multibody car."""
