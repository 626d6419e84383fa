"""stlmission: STL missions for aerial robots."""
