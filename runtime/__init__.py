"""stlmission.runtime"""
