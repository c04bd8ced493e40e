auth:
  tokne: secret
