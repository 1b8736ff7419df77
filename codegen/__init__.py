"""C sources of hmpc's solvers and the generated-C deployment tree."""
