"""Continuous task transitions (Kim et al., Section III, eqs. 11-18): :mod:`.solver`."""
