"""The ONNX side of the model contract (docs/model_contract.md): the metadata a model carries, the
export of a trained network, ensembles of networks as one model, and reading a model back."""
