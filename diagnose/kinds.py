"""The model kinds the diagnoser can train, their names in the paper, the precisions a torch model can
predict in, and the defaults the CLI shows.

Light on purpose (no numpy, no torch): ``jointdiag --help`` reads it."""

MODEL_KINDS = ("resnet", "cnn", "lstm", "mlp", "svm")
PAPER_NAMES = {"svm": "SVM", "mlp": "ANN", "cnn": "CNN", "lstm": "LSTM", "resnet": "ResNet"}
PRECISIONS = ("fp32", "bf16")  # bf16: autocast, for CPUs with native bfloat16 (AVX512-BF16 / AMX)
DEFAULT_FALSE_ALARMS_PER_HOUR = 0.1  # per joint: one false fault window in ten hours of normal operation
