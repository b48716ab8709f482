"""The model kinds the diagnoser can train, and their names in the paper (light: the CLI's --help reads it)."""

MODEL_KINDS = ("resnet", "cnn", "lstm", "mlp", "svm")
PAPER_NAMES = {"svm": "SVM", "mlp": "ANN", "cnn": "CNN", "lstm": "LSTM", "resnet": "ResNet"}
