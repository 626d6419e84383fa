"""stlmission.experiments.sweep"""
