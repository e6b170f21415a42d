"""MLflow "model from code" entry: the file MLflow stores with each logged decoder.

Loading it defines the pyfunc model by code rather than by unpickling an object.
"""

import mlflow

from hhi_ml.tracking.models import DecoderModel

mlflow.models.set_model(DecoderModel())
