//! The DDS side: the ROS 2 node, its three topics and their QoS, and the loop that feeds
//! arriving maps to the worker and publishes its answers.

use std::sync::{Arc, RwLock};

use futures::StreamExt;
use ros2_client::dds::rustdds::{DomainParticipantBuilder, RTPSEntity};
use ros2_client::qos::{Durability, History, Liveliness, QosProfile, Reliability, WhenFull};
use ros2_client::{Context, Name, Node, NodeName, NodeOptions, ParameterValue, Publisher};

use crate::args::{ArgsError, Names, RosArgs};
use crate::msg::OccupancyGrid;
use crate::pipeline::{self, Incoming, Latest, Output, Stats};
use crate::predict::{Prediction, Predictor};
use crate::settings::Settings;

/// The node's name when `__node` does not set one.
pub const DEFAULT_NODE_NAME: &str = "mapmae_ros2";

/// What `map_server` and `slam_toolbox` publish `/map` with: reliable, transient local, the
/// last map only. Transient local is what lets a node that joins late (this one on `/map`,
/// Nav2 on `/map_predicted`) get the current map at once instead of waiting for the next.
pub fn map_qos() -> QosProfile {
    QosProfile {
        reliability: Reliability::Reliable {
            // A large map is many fragments; give the send window time to drain rather than
            // fail the publication.
            when_full: WhenFull::Wait(std::time::Duration::from_secs(1)),
        },
        durability: Durability::TransientLocal,
        history: History::KeepLast { depth: 1 },
        deadline: None,
        lifespan: None,
        liveliness: Liveliness::Automatic,
        liveliness_lease: None,
    }
}

/// Why the node could not start; once it runs, nothing it receives stops it.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Args(#[from] ArgsError),
    #[error("parameter {0}")]
    Parameter(String),
    #[error("{0}")]
    Environment(String),
    #[error("{what}: {detail}")]
    Dds { what: String, detail: String },
}

fn dds(what: impl Into<String>, detail: impl std::fmt::Display) -> NodeError {
    NodeError::Dds {
        what: what.into(),
        detail: detail.to_string(),
    }
}

/// The DDS domain from `ROS_DOMAIN_ID` (0 when unset), as every ROS 2 node reads it.
pub fn domain_id() -> Result<u16, NodeError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(v) if v.trim().is_empty() => Ok(0),
        Ok(v) => {
            let id: u16 = v.trim().parse().map_err(|_| {
                NodeError::Environment(format!("ROS_DOMAIN_ID `{v}` is not a number"))
            })?;
            // RTPS maps a domain to ports 7400 + 250 * id: above 232 they run past 65535.
            if id > 232 {
                return Err(NodeError::Environment(format!(
                    "ROS_DOMAIN_ID {id} is over 232, the last usable domain"
                )));
            }
            Ok(id)
        }
    }
}

/// Whether discovery stays on this machine: `ROS_LOCALHOST_ONLY=1` (Humble) or
/// `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (Iron and later).
pub fn localhost_only() -> bool {
    let var = |k: &str| std::env::var(k).unwrap_or_default();
    var("ROS_LOCALHOST_ONLY").trim() == "1"
        || var("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .trim()
            .eq_ignore_ascii_case("localhost")
}

fn context() -> Result<Context, NodeError> {
    let domain = domain_id()?;
    let mut builder = DomainParticipantBuilder::new(domain);
    if localhost_only() {
        builder = builder.with_only_networks([std::net::Ipv4Addr::LOCALHOST]);
    }
    let participant = builder
        .build()
        .map_err(|e| dds(format!("cannot join DDS domain {domain}"), e))?;
    Context::from_domain_participant(participant)
        .map_err(|e| dds("cannot start ROS 2 on the participant", e))
}

/// Publishes each answer with the input's header and info.
struct Topics<'a> {
    node: &'a Node,
    predicted: Publisher<OccupancyGrid>,
    uncertainty: Publisher<OccupancyGrid>,
}

impl Output for Topics<'_> {
    fn publish(&mut self, job: &Incoming, p: &Prediction) -> Result<(), String> {
        self.predicted
            .publish(job.map.with_data(p.predicted.clone()))
            .map_err(|e| format!("/map_predicted: {e:?}"))?;
        if let Some(u) = &p.uncertainty {
            self.uncertainty
                .publish(job.map.with_data(u.clone()))
                .map_err(|e| format!("/map_uncertainty: {e:?}"))?;
        }
        Ok(())
    }

    fn now_nanos(&self) -> i64 {
        self.node.time_now().to_nanos()
    }
}

fn topic_name(names: &Names, name: &str) -> Result<(String, Name), NodeError> {
    let full = names.topic(name)?;
    let parsed = Name::parse(&full).map_err(|e| dds(format!("topic `{full}`"), e))?;
    Ok((full, parsed))
}

/// Runs the node until `shutdown` resolves.
pub async fn run(
    ros: RosArgs,
    predictor: Predictor,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), NodeError> {
    let names = Names::new(DEFAULT_NODE_NAME, &ros)?;
    let mut initial = Settings::default();
    let mut sim_time = None;
    for (name, value) in crate::args::parameters(&ros, &names)? {
        if name == "use_sim_time" {
            sim_time = Some(value);
            continue;
        }
        initial.apply(&name, &value).map_err(NodeError::Parameter)?;
    }
    let settings = Arc::new(RwLock::new(initial.clone()));
    let (check, set) = (settings.clone(), settings.clone());
    let mut options = NodeOptions::new()
        .enable_rosout(false)
        .parameter_validator(Box::new(move |name, value| {
            let mut s = check.read().unwrap_or_else(|p| p.into_inner()).clone();
            s.apply(name, value)
        }))
        .parameter_set_action(Box::new(move |name, value| {
            let r = set
                .write()
                .unwrap_or_else(|p| p.into_inner())
                .apply(name, value);
            if r.is_ok() {
                tracing::info!(parameter = name, ?value, "parameter set");
            }
            r
        }));
    for (name, value) in initial.declared() {
        options = options.declare_parameter(name, value);
    }
    if let Some(v) = sim_time {
        options = options.declare_parameter("use_sim_time", v);
    }

    let context = context()?;
    let node_name = NodeName::new(&names.namespace, &names.node)
        .map_err(|e| dds(format!("node name {}/{}", names.namespace, names.node), e))?;
    let mut node = context
        .new_node(node_name, options)
        .map_err(|e| dds("cannot create the node", e))?;
    let qos = map_qos();
    let topic = |name: &str| -> Result<_, NodeError> {
        let (full, parsed) = topic_name(&names, name)?;
        let t = node
            .create_topic(&parsed, OccupancyGrid::type_name(), &qos)
            .map_err(|e| dds(format!("cannot create topic {full}"), e))?;
        Ok((full, t))
    };
    let (map_name, map_topic) = topic("map")?;
    let (pred_name, pred_topic) = topic("map_predicted")?;
    let (unc_name, unc_topic) = topic("map_uncertainty")?;
    let subscription = node
        .create_subscription::<OccupancyGrid>(&map_topic, None)
        .map_err(|e| dds(format!("cannot subscribe to {map_name}"), e))?;
    let predicted = node
        .create_publisher::<OccupancyGrid>(&pred_topic, None)
        .map_err(|e| dds(format!("cannot publish {pred_name}"), e))?;
    let uncertainty = node
        .create_publisher::<OccupancyGrid>(&unc_topic, None)
        .map_err(|e| dds(format!("cannot publish {unc_name}"), e))?;
    let spinner = node
        .spinner()
        .map_err(|e| dds("cannot start the node's spinner", e))?;
    tracing::info!(
        node = %names.fully_qualified(), domain = context.domain_id(),
        participant = ?context.domain_participant().guid().prefix,
        localhost_only = localhost_only(), input = %map_name, predicted = %pred_name,
        uncertainty = %unc_name, server_url = %initial.server_url,
        use_sim_time = matches!(node.get_parameter("use_sim_time"), Some(ParameterValue::Boolean(true))),
        "node started"
    );

    let latest = Latest::<Incoming>::default();
    let stats = Stats::default();
    let receive = async {
        let mut stream = std::pin::pin!(subscription.async_stream());
        while let Some(item) = stream.next().await {
            match item {
                Ok((map, _)) => pipeline::accept(&latest, &stats, map),
                // A sample that does not decode as an OccupancyGrid: logged, and the next one
                // is read as usual.
                Err(e) => {
                    Stats::count(&stats.malformed);
                    tracing::warn!(error = ?e, "undecodable message on {map_name} skipped");
                }
            }
        }
    };
    let out = Topics {
        node: &node,
        predicted,
        uncertainty,
    };
    let work = pipeline::run(&latest, &settings, &stats, predictor, out);
    tokio::select! {
        _ = receive => tracing::error!("the subscription ended"),
        _ = work => {}
        r = spinner.spin() => {
            if let Err(e) = r {
                tracing::error!(error = ?e, "the node's spinner stopped");
            }
        }
        _ = shutdown => tracing::info!("shutting down"),
    }
    tracing::info!(
        received = Stats::get(&stats.received),
        published = Stats::get(&stats.published),
        dropped = Stats::get(&stats.dropped),
        malformed = Stats::get(&stats.malformed),
        refused = Stats::get(&stats.refused),
        stale = Stats::get(&stats.stale),
        retries = Stats::get(&stats.retries),
        "stopped"
    );
    Ok(())
}
