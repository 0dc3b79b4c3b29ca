//! [`RosNode`]: a ros2-client node set up the way every haltere node needs.

use ros2_client::{
    Context, Name, Node, NodeName, NodeOptions, ParameterValue, Publisher, QosProfile, Server,
    ServiceMapping, Subscription,
};

use crate::args::NodeArgs;
use crate::clock::NodeClock;
use crate::log::Logger;
use crate::params::{to_parameters, Loaded, NodeParams, ParamHandle, USE_SIM_TIME};

/// Why a node could not start, or stopped. Printed by the binary, which
/// exits 1 (2 for a bad command line or bad parameters, 3 for a silent peer).
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Args(#[from] crate::args::ArgsError),
    #[error(transparent)]
    Params(#[from] crate::params::ParamsError),
    #[error(transparent)]
    Domain(#[from] crate::domain::DomainIdError),
    #[error("ROS 2: {0}")]
    Ros(String),
    /// A lockstep peer stayed silent past its time-out; the message names
    /// the topic waited for.
    #[error("{0}")]
    PeerTimeout(String),
}

impl StartError {
    /// Exit code: 2 for a usage or parameter error, 3 for a lockstep peer
    /// time-out, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            StartError::Args(_) | StartError::Params(_) | StartError::Domain(_) => 2,
            StartError::PeerTimeout(_) => 3,
            StartError::Ros(_) => 1,
        }
    }
}

fn ros<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> StartError + '_ {
    move |e| StartError::Ros(format!("{what}: {e:?}"))
}

/// The ros2-client server of a service type `S`.
pub type ServiceServer<S> =
    Server<<S as haltere_msgs::RosService>::Request, <S as haltere_msgs::RosService>::Response>;

/// A running ROS 2 node with typed parameters `P`.
pub struct RosNode<P: NodeParams> {
    pub node: Node,
    pub params: ParamHandle<P>,
    pub clock: NodeClock,
    pub log: Logger,
    pub args: NodeArgs,
    pub domain_id: u16,
    // Keeps the DDS participant alive for as long as the node.
    _context: Context,
}

impl<P: NodeParams> RosNode<P> {
    /// Loads the parameters (defaults, then each `--params-file`, then `-p`),
    /// joins the domain in `ROS_DOMAIN_ID`, creates the node with every
    /// parameter declared and validated, spawns its spinner and, under
    /// `use_sim_time`, a `/clock` subscriber. Call inside a tokio runtime.
    pub fn start(default_name: &str, args: NodeArgs) -> Result<RosNode<P>, StartError> {
        let base = args
            .node_name
            .clone()
            .unwrap_or_else(|| default_name.to_owned());
        let namespace = args.namespace.clone().unwrap_or_else(|| "/".to_owned());
        let fqn = if namespace == "/" {
            format!("/{base}")
        } else {
            format!("{namespace}/{base}")
        };

        let mut loaded = Loaded::<P>::default();
        for file in &args.params_files {
            loaded.apply_file(file, &base, &fqn)?;
        }
        for (name, value) in &args.overrides {
            loaded.apply_override(name, value)?;
        }
        loaded
            .params
            .validate()
            .map_err(|e| crate::params::ParamsError::Value {
                origin: "parameters".into(),
                reason: crate::params::refused(&e),
            })?;

        crate::log::dds_log_from_env();
        let domain_id = crate::domain::domain_id_from_env()?;
        crate::domain::discovery_range_from_env()?;
        let context = crate::domain::dds_context_in_enclave(domain_id, args.enclave.as_deref())
            .map_err(StartError::Ros)?;

        let handle = ParamHandle::new(loaded.params.clone());
        let declared = to_parameters(&loaded.params).map_err(crate::params::ParamsError::Struct)?;
        let mut options = NodeOptions::new()
            .enable_rosout(true)
            .declare_parameter(USE_SIM_TIME, ParameterValue::Boolean(loaded.use_sim_time));
        for (name, value) in declared {
            options = options.declare_parameter(&name, value);
        }
        // ros2-client runs the validator (and then the set action) for the
        // declared values too, when the node is created; both accept them.
        let check = handle.clone();
        let set = handle.clone();
        let log_sets = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
        let log_sets2 = log_sets.clone();
        options = options
            .parameter_validator(Box::new(move |name, value| check.check(name, value)))
            .parameter_set_action(Box::new(move |name, value| {
                let r = set.set(name, value);
                if r.is_ok() {
                    if let Ok(mut v) = log_sets2.lock() {
                        v.push(format!("{name} = {value:?}"));
                    }
                }
                r
            }));

        let mut node = context
            .new_node(
                NodeName::new(&namespace, &base).map_err(ros("node name"))?,
                options,
            )
            .map_err(ros("create the node"))?;
        handle.mark_running();
        tokio::spawn(node.spinner().map_err(ros("node spinner"))?.spin());

        let log = Logger::new(node.logging_handle(), base.clone());
        let clock = NodeClock::new(loaded.use_sim_time);
        if loaded.use_sim_time {
            let task = clock.subscribe(&mut node).map_err(StartError::Ros)?;
            tokio::spawn(task);
        }
        log.info(format!(
            "started on ROS_DOMAIN_ID {domain_id}{}; parameters: {:?}",
            if loaded.use_sim_time {
                ", use_sim_time (listening to /clock)"
            } else {
                ""
            },
            loaded.params
        ));
        Ok(RosNode {
            node,
            params: handle,
            clock,
            log,
            args,
            domain_id,
            _context: context,
        })
    }

    /// The topic for a default name, after `-r` remaps.
    pub fn topic_name(&self, default: &str) -> String {
        self.args.resolve_topic(default)
    }

    fn parse_topic(&self, default: &str) -> Result<(Name, String), StartError> {
        let name = self.topic_name(default);
        let parsed =
            Name::parse(&name).map_err(|e| StartError::Ros(format!("topic {name:?}: {e}")))?;
        Ok((parsed, name))
    }

    /// A publisher of `T` on the (remapped) `default` topic.
    pub fn publisher<T: haltere_msgs::RosType + serde::Serialize>(
        &mut self,
        default: &str,
        qos: &QosProfile,
    ) -> Result<(Publisher<T>, String), StartError> {
        let (parsed, name) = self.parse_topic(default)?;
        let topic = self
            .node
            .create_topic(&parsed, T::message_type_name(), qos)
            .map_err(ros("create topic"))?;
        let p = self
            .node
            .create_publisher::<T>(&topic, None)
            .map_err(ros("create publisher"))?;
        Ok((p, name))
    }

    /// A subscription of `T` on the (remapped) `default` topic.
    pub fn subscription<T: haltere_msgs::RosType + serde::de::DeserializeOwned + 'static>(
        &mut self,
        default: &str,
        qos: &QosProfile,
    ) -> Result<(Subscription<T>, String), StartError> {
        let (parsed, name) = self.parse_topic(default)?;
        let topic = self
            .node
            .create_topic(&parsed, T::message_type_name(), qos)
            .map_err(ros("create topic"))?;
        let s = self
            .node
            .create_subscription::<T>(&topic, None)
            .map_err(ros("create subscription"))?;
        Ok((s, name))
    }

    /// The node's fully qualified name, e.g. `/fly_plant`.
    pub fn fully_qualified_name(&self) -> String {
        self.node.fully_qualified_name()
    }

    /// A server of service `S` on the node's private name `~/name`
    /// (`/<node>/<name>`), with ros2-client's enhanced mapping (what rclpy
    /// clients use) and reliable keep-last 10 request and reply topics.
    /// Returns the server and the full service name.
    pub fn private_server<S>(
        &mut self,
        name: &str,
    ) -> Result<(ServiceServer<S>, String), StartError>
    where
        S: haltere_msgs::RosService,
        S::Request: Clone + 'static,
        S::Response: 'static,
    {
        let fqn = self.fully_qualified_name();
        let full = format!("{fqn}/{name}");
        let parsed = Name::new(&fqn, name)
            .map_err(|e| StartError::Ros(format!("service name {full:?}: {e}")))?;
        let qos = crate::qos::command_publisher();
        let server = self
            .node
            .create_server::<S::Request, S::Response>(
                ServiceMapping::Enhanced,
                &parsed,
                &S::service_type_name(),
                qos.clone(),
                qos,
            )
            .map_err(ros("create service server"))?;
        Ok((server, full))
    }

    /// Stops the spinner; call before returning from `main`.
    pub fn shutdown(&self) {
        self.node.stop_spinner();
    }
}

/// The common `main` of a node binary: parse the command line (print usage
/// for `--help`), build the runtime and run `body`; on a start error print it
/// and exit 2 (usage, parameters) or 1.
pub fn run_node<F, Fut>(program: &str, about: &str, body: F) -> !
where
    F: FnOnce(NodeArgs) -> Fut,
    Fut: std::future::Future<Output = Result<(), StartError>>,
{
    let args = match NodeArgs::from_env() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{program}: {e}\n\n{}", NodeArgs::usage(program, about));
            std::process::exit(2);
        }
    };
    if args.help {
        print!("{}", NodeArgs::usage(program, about));
        std::process::exit(0);
    }
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("{program}: cannot start the async runtime: {e}");
            std::process::exit(1);
        }
    };
    let result = rt.block_on(body(args));
    // Don't wait for ros2-client's background tasks: they log harmless
    // "Disconnected" errors while the participant is torn down.
    rt.shutdown_timeout(std::time::Duration::from_millis(200));
    match result {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            eprintln!("{program}: {e}");
            std::process::exit(e.exit_code());
        }
    }
}
