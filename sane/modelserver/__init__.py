"""Bring your own detector: the contract between the platform (the client) and a model server.

``contract`` builds the requests and validates the answers (docs/model-server.md, version
``CONTRACT_VERSION``); ``client`` speaks it over HTTP with time-outs, retries and a limit on
concurrent calls; ``sane.serve`` is the reference server. Pure Python and numpy: no Django.
"""

from sane.modelserver.contract import (  # noqa: F401
    CONTRACT_VERSION,
    ContractError,
    Prediction,
    build_predict_request,
    decode_points,
    encode_points,
    parse_predict_response,
)
