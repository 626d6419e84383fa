"""stlmission.compiler.vehicles"""
