//! Finding Motive servers on the network: NAT_DISCOVERY broadcast to the command port, and the
//! SERVERINFO each server answers with (name, versions, data port, multicast group).

use super::client::client_sender;
use super::wire::{self, Message, ServerInfo};
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};
use std::time::Duration;
use tokio::net::UdpSocket;

/// A Motive that answered.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Found {
    /// Where it answered from (its command socket).
    pub addr: SocketAddr,
    /// What it said.
    pub info: ServerInfo,
}

/// Errors of discovery.
#[derive(Debug, thiserror::Error)]
pub(crate) enum DiscoverError {
    /// A socket could not be set up.
    #[error("cannot send the discovery from {local}: {source}")]
    Socket {
        /// The local address.
        local: Ipv4Addr,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Sends DISCOVERY from `local` to `to` (the broadcast address and command port, normally
/// 255.255.255.255:1510) and collects the SERVERINFO answers for `wait`.
pub(crate) async fn discover(
    local: Ipv4Addr,
    to: SocketAddrV4,
    wait: Duration,
) -> Result<Vec<Found>, DiscoverError> {
    let err = |source| DiscoverError::Socket { local, source };
    let socket = UdpSocket::bind(SocketAddrV4::new(local, 0))
        .await
        .map_err(err)?;
    socket.set_broadcast(true).map_err(err)?;
    let packet = super::encode::discovery(&client_sender()).unwrap_or_default();
    socket.send_to(&packet, to).await.map_err(err)?;
    let mut found: Vec<Found> = Vec::new();
    let mut buf = vec![0u8; 65536];
    let deadline = tokio::time::Instant::now() + wait;
    while let Ok(Ok((n, from))) =
        tokio::time::timeout_at(deadline, socket.recv_from(&mut buf)).await
    {
        match wire::parse_message(&buf[..n], None) {
            Ok(Message::ServerInfo(info)) if !found.iter().any(|f| f.addr == from) => {
                found.push(Found { addr: from, info })
            }
            Ok(_) => {}
            Err(e) => tracing::debug!("ignored a reply from {from} to the discovery: {e}"),
        }
    }
    Ok(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_fake_motive_answers_the_discovery() {
        let motive = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
        let port = motive.local_addr().expect("addr").port();
        let info = include_bytes!(
            "../../tests/fixtures/natnet/python_natnet/natnet3/serverinfo_packet_v3.bin"
        )
        .to_vec();
        let answer = tokio::spawn(async move {
            let mut buf = [0u8; 1024];
            let (n, from) = motive.recv_from(&mut buf).await.expect("discovery");
            assert_eq!(
                u16::from_le_bytes([buf[0], buf[1]]),
                wire::NAT_DISCOVERY,
                "a DISCOVERY packet"
            );
            assert!(matches!(
                wire::parse_message(&buf[..n], None),
                Ok(Message::Discovery(_))
            ));
            motive.send_to(&info, from).await.expect("answer");
        });
        let found = discover(
            Ipv4Addr::LOCALHOST,
            SocketAddrV4::new(Ipv4Addr::LOCALHOST, port),
            Duration::from_millis(500),
        )
        .await
        .expect("discover");
        answer.await.expect("fake motive");
        assert_eq!(found.len(), 1);
        assert_eq!(found[0].info.app_name, "Motive");
        assert_eq!(
            found[0].info.bitstream(),
            wire::Version { major: 3, minor: 0 }
        );
    }
}
