"""Offline analysis of recorded bags: metrics, figures, reports."""
