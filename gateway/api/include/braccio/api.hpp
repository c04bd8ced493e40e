#pragma once
// The generated API (proto/braccio/v1/api.proto), in one include.
#include "braccio/v1/api.pb.h"
