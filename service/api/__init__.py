"""HTTP routes: thin routers over the job layer."""
