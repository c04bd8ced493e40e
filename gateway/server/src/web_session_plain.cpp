// The web port's sessions over plain TCP; the templates are in web_session_impl.hpp.
#include "web_session_impl.hpp"

namespace braccio::gateway {

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"  // as in web_session_impl.hpp
#endif

template class BasicWebSocketPeer<PlainWebStream>;
template class BasicHttpSession<PlainWebStream>;

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

}  // namespace braccio::gateway
