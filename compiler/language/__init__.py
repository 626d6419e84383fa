"""stlmission.compiler.language"""
