"""The cooperative whole-body QP: variable layout, per-tick model, constraints, costs and the
formulation that assembles them from the generic toolkit in :mod:`coop_qp.qp`."""
