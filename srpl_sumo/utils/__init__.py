"""Small shared helpers: atomic writes, provenance (versions, scenario-set hash), seeding."""
