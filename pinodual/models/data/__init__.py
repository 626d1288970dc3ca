"""Packaged robot tables (package data): Franka Emika Panda in modified DH."""
