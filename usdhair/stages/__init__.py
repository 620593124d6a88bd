"""Pipeline stages, one module each, in the order of the paper (§3.1–3.8).

Every stage is a pure function on NumPy arrays with keyword-only parameters; none mutates
its inputs.
"""
