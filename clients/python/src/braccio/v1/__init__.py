"""The API's messages, generated from proto/braccio/v1/api.proto when the package is built."""
