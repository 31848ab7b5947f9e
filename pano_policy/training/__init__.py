"""Reporting what training gives: metrics, tables and figures of a trained network."""
