"""MuJoCo side of coop_qp: the scene built from the same URDFs, and the closed-loop runner."""
