"""jointdiag's model side: models, training, checkpoints, embeddings, the Rerun sink, batch
analysis, benchmarks and the command line. It uses ``replay``'s public API only."""
