"""The paper's method: palm pointing constraint, palm sampler, local planner, planner API and verifier."""
