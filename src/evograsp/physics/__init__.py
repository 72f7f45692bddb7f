"""Differentiable physics terms of canonical poses against an object's signed distance."""

from evograsp.physics.terms import (
    PhysicsTerms,
    contact_count,
    erf,
    penetration_mm,
    physics_terms,
    spf,
    sphere_depth,
    srf,
)

__all__ = ["PhysicsTerms", "contact_count", "erf", "penetration_mm", "physics_terms", "spf", "sphere_depth", "srf"]
