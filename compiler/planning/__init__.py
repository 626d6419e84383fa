"""stlmission.compiler.planning"""
