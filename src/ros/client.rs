//! DDS plumbing shared by the plant node and external controllers (cargo feature `ros2`):
//! a node on a domain participant that honours `ROS_DOMAIN_ID` and the localhost-only
//! settings, typed publishers and subscriptions with the QoS of the plan, and waiting for
//! discovery.

use super::msg::RosMessage;
use super::{RosError, StateQos};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};

/// Wakes a [`Waker`]'s poll from another thread.
pub type Wake = ros2_client::dds::rustdds::mio1::Waker;
use ros2_client::dds::rustdds::{DomainParticipantBuilder, QosPolicies};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};

fn dds<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> RosError + '_ {
    move |e| RosError::Dds(format!("{what}: {e}"))
}

/// Reliable, volatile, keep last 10: the ROS 2 default for state and commands.
pub fn reliable_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// The ROS 2 sensor-data QoS: best effort, volatile, keep last 5.
pub(crate) fn sensor_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 5 })
}

/// The QoS of a state topic.
pub fn state_qos(q: StateQos) -> QosProfile {
    match q {
        StateQos::Reliable => reliable_qos(),
        StateQos::SensorData => sensor_qos(),
    }
}

/// A ROS 2 node with its context; the node's spinner (graph and discovery bookkeeping) runs on
/// a thread of its own.
pub struct RosNode {
    /// The node.
    pub node: Node,
    context: Context,
    spinner: Option<std::thread::JoinHandle<()>>,
}

impl RosNode {
    /// A node `name` in `namespace` on DDS domain `domain_id`; with `localhost_only` the
    /// participant uses the loopback interface only.
    pub fn open(
        name: &str,
        namespace: &str,
        domain_id: u16,
        localhost_only: bool,
    ) -> Result<Self, RosError> {
        let mut b = DomainParticipantBuilder::new(domain_id);
        if localhost_only {
            b = b.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
        }
        let dp = b.build().map_err(dds("domain participant"))?;
        let context = Context::from_domain_participant(dp).map_err(dds("context"))?;
        let node_name = NodeName::new(namespace, name).map_err(dds("node name"))?;
        let mut node = context
            .new_node(node_name, NodeOptions::new().enable_rosout(false))
            .map_err(dds("node"))?;
        let spinner = node.spinner().map_err(dds("spinner"))?;
        let spinner = std::thread::Builder::new()
            .name("ros2-spinner".into())
            .spawn(move || {
                let _ = futures::executor::block_on(spinner.spin());
            })
            .map_err(dds("spinner thread"))?;
        Ok(Self {
            node,
            context,
            spinner: Some(spinner),
        })
    }

    /// Leaves the domain at once: stops the spinner and drops the node and the participant
    /// in this thread, so that RustDDS disposes of every endpoint and of the participant (peers
    /// see it leave now, not when its lease runs out). Publishers and subscriptions of the
    /// node must be dropped before.
    pub fn close(mut self) {
        self.node.stop_spinner();
        if let Some(h) = self.spinner.take() {
            let _ = h.join();
        }
        let Self { node, context, .. } = self;
        drop(node);
        drop(context);
    }

    /// QoS of the endpoints discovered on the fully qualified topic `name` that cannot match
    /// a local endpoint of QoS `local`: remote writers when `writers` (offered against the
    /// local reader's request), else remote readers (the local writer's offer against
    /// theirs). Each as `(remote QoS, the policy that fails)`.
    pub(crate) fn incompatible(
        &self,
        name: &str,
        local: &QosProfile,
        writers: bool,
    ) -> Vec<(QosProfile, String)> {
        let dds_name = format!("rt/{}", name.trim_start_matches('/'));
        let local = QosPolicies::from(local);
        let dp = self.context.domain_participant();
        let remote: Vec<QosPolicies> = if writers {
            dp.discovered_writers()
                .iter()
                .filter(|w| w.publication_topic_data.topic_name == dds_name)
                .map(|w| w.publication_topic_data.qos())
                .collect()
        } else {
            dp.discovered_readers()
                .iter()
                .filter(|r| r.subscription_topic_data.topic_name() == &dds_name)
                .map(|r| r.subscription_topic_data.qos())
                .collect()
        };
        remote
            .into_iter()
            .filter_map(|q| {
                let fail = if writers {
                    q.compliance_failure_wrt(&local)
                } else {
                    local.compliance_failure_wrt(&q)
                };
                fail.map(|p| (QosProfile::from(&q), format!("{p:?}").to_lowercase()))
            })
            .collect()
    }

    /// How many endpoints are discovered on the fully qualified topic `name` (writers or
    /// readers), matched or not.
    pub fn discovered(&self, name: &str, writers: bool) -> usize {
        if writers {
            self.node.publisher_count(name)
        } else {
            self.node.subscription_count(name)
        }
    }

    fn topic<T: RosMessage>(
        &mut self,
        name: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, RosError> {
        let (pkg, ty) = T::TYPE;
        let n = Name::parse(name).map_err(dds(name))?;
        self.node
            .create_topic(&n, MessageTypeName::new(pkg, ty), qos)
            .map_err(dds(name))
    }

    /// A publisher of `T` on the fully qualified topic `name`.
    pub fn publisher<T: RosMessage + Serialize>(
        &mut self,
        name: &str,
        qos: &QosProfile,
    ) -> Result<Publisher<T>, RosError> {
        let topic = self.topic::<T>(name, qos)?;
        self.node
            .create_publisher(&topic, Some(qos.clone()))
            .map_err(dds(name))
    }

    /// A subscription to `T` on the fully qualified topic `name`.
    pub fn subscription<T: RosMessage + DeserializeOwned + 'static>(
        &mut self,
        name: &str,
        qos: &QosProfile,
    ) -> Result<Subscription<T>, RosError> {
        let topic = self.topic::<T>(name, qos)?;
        self.node
            .create_subscription(&topic, Some(qos.clone()))
            .map_err(dds(name))
    }

    /// Waits until `done(node)` holds, polling every millisecond, up to `timeout`; `what`
    /// names what is awaited in the error.
    pub fn wait_until(
        &self,
        timeout: Duration,
        what: &str,
        mut done: impl FnMut(&Node) -> bool,
    ) -> Result<(), RosError> {
        let t0 = Instant::now();
        while !done(&self.node) {
            if t0.elapsed() > timeout {
                return Err(RosError::Discovery(format!(
                    "{what} not discovered within {:.1} s",
                    timeout.as_secs_f64()
                )));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }
}

/// A QoS in words: reliability, durability, deadline, liveliness (the policies that decide
/// whether two endpoints match; history is not announced in discovery).
pub(crate) fn describe_qos(q: &QosProfile) -> String {
    use ros2_client::qos::{Liveliness, Reliability};
    let rel = match q.reliability {
        Reliability::BestEffort => "best effort",
        Reliability::Reliable { .. } => "reliable",
    };
    let dur = match q.durability {
        Durability::Volatile => "volatile",
        Durability::TransientLocal => "transient local",
    };
    let deadline = q
        .deadline
        .map(|d| format!(", deadline {:.3} s", d.as_secs_f64()))
        .unwrap_or_default();
    let live = match q.liveliness {
        Liveliness::Automatic => "",
        Liveliness::ManualByTopic => ", liveliness manual by topic",
    };
    format!("{rel}, {dur}{deadline}{live}")
}

/// Publishes, turning the crate's error into ours.
pub fn publish<T: Serialize>(p: &Publisher<T>, m: T, what: &str) -> Result<(), RosError> {
    p.publish(m)
        .map_err(|e| RosError::Dds(format!("publish on {what}: {e}")))
}

/// Takes every pending message of a subscription (read errors, such as a sample that does not
/// decode, are counted in `bad`).
pub fn drain<T: DeserializeOwned + 'static>(s: &Subscription<T>, out: &mut Vec<T>, bad: &mut u64) {
    loop {
        match s.take() {
            Ok(Some((m, _))) => out.push(m),
            Ok(None) => break,
            Err(_) => *bad += 1,
        }
    }
}

/// A poller woken by the arrival of data on registered subscriptions.
pub struct Waker {
    poll: Poll,
    events: Events,
}

impl Waker {
    /// An empty poller.
    pub fn new() -> Result<Self, RosError> {
        Ok(Self {
            poll: Poll::new().map_err(dds("poll"))?,
            events: Events::with_capacity(16),
        })
    }

    /// Registers a subscription.
    pub fn register<T: DeserializeOwned + 'static>(
        &mut self,
        s: &mut Subscription<T>,
        token: usize,
    ) -> Result<(), RosError> {
        self.poll
            .registry()
            .register(s, Token(token), Interest::READABLE)
            .map_err(dds("poll register"))
    }

    /// A handle that wakes this poller from another thread (events under `token`).
    pub fn waker(&self, token: usize) -> Result<Wake, RosError> {
        Wake::new(self.poll.registry(), Token(token)).map_err(dds("poll waker"))
    }

    /// Blocks until data may have arrived or `timeout` passed.
    pub fn wait(&mut self, timeout: Duration) -> Result<(), RosError> {
        match self.poll.poll(&mut self.events, Some(timeout)) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => Ok(()),
            Err(e) => Err(RosError::Dds(format!("poll: {e}"))),
        }
    }
}
