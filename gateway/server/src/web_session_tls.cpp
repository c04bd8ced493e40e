// The web port's sessions over TLS (listen.tls); the templates are in web_session_impl.hpp.
#include "web_session_impl.hpp"

namespace braccio::gateway {

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"  // as in web_session_impl.hpp
#endif

template class BasicWebSocketPeer<TlsWebStream>;
template class BasicHttpSession<TlsWebStream>;

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

}  // namespace braccio::gateway
