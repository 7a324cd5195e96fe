"""The job layer: the study store, the runners that execute samples, and the manager that drives them."""
