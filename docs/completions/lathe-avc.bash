_lathe__avc() {
    local i cur prev opts cmd
    COMPREPLY=()
    if [[ "${BASH_VERSINFO[0]}" -ge 4 ]]; then
        cur="$2"
    else
        cur="${COMP_WORDS[COMP_CWORD]}"
    fi
    prev="$3"
    cmd=""
    opts=""

    for i in "${COMP_WORDS[@]:0:COMP_CWORD}"
    do
        case "${cmd},${i}" in
            ",$1")
                cmd="lathe__avc"
                ;;
            lathe__avc,can-conformance)
                cmd="lathe__avc__subcmd__can__subcmd__conformance"
                ;;
            lathe__avc,can-device)
                cmd="lathe__avc__subcmd__can__subcmd__device"
                ;;
            lathe__avc,check)
                cmd="lathe__avc__subcmd__check"
                ;;
            lathe__avc,commission)
                cmd="lathe__avc__subcmd__commission"
                ;;
            lathe__avc,config-template)
                cmd="lathe__avc__subcmd__config__subcmd__template"
                ;;
            lathe__avc,dare)
                cmd="lathe__avc__subcmd__dare"
                ;;
            lathe__avc,design)
                cmd="lathe__avc__subcmd__design"
                ;;
            lathe__avc,disturbance-fit)
                cmd="lathe__avc__subcmd__disturbance__subcmd__fit"
                ;;
            lathe__avc,experiment)
                cmd="lathe__avc__subcmd__experiment"
                ;;
            lathe__avc,gateway)
                cmd="lathe__avc__subcmd__gateway"
                ;;
            lathe__avc,gateway-user)
                cmd="lathe__avc__subcmd__gateway__subcmd__user"
                ;;
            lathe__avc,generate-docs)
                cmd="lathe__avc__subcmd__generate__subcmd__docs"
                ;;
            lathe__avc,identify)
                cmd="lathe__avc__subcmd__identify"
                ;;
            lathe__avc,lobes)
                cmd="lathe__avc__subcmd__lobes"
                ;;
            lathe__avc,microhardness)
                cmd="lathe__avc__subcmd__microhardness"
                ;;
            lathe__avc,monitor)
                cmd="lathe__avc__subcmd__monitor"
                ;;
            lathe__avc,plan)
                cmd="lathe__avc__subcmd__plan"
                ;;
            lathe__avc,run)
                cmd="lathe__avc__subcmd__run"
                ;;
            lathe__avc,simulate)
                cmd="lathe__avc__subcmd__simulate"
                ;;
            lathe__avc__subcmd__gateway__subcmd__user,add)
                cmd="lathe__avc__subcmd__gateway__subcmd__user__subcmd__add"
                ;;
            *)
                ;;
        esac
    done

    case "${cmd}" in
        lathe__avc)
            opts="-h -V --help --version can-device can-conformance check commission config-template design plan disturbance-fit dare lobes microhardness run simulate identify experiment monitor gateway gateway-user generate-docs"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 1 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__can__subcmd__conformance)
            opts="-c -h -V --iface --config --json --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --iface)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__can__subcmd__device)
            opts="-c -h -V --iface --config --realtime-priority --seed --silent-after --stale-counter-after --bus-off-after --emcy-after --heartbeat-loss-after --enobufs-after --enobufs-iface --sensor-fault-after --spoof-tpdo-after --foreign-sync-after --nmt-reset-amplifier-after --probe-drift-ppm --probe-clock-stop-after --duplicate-tpdo-after --early-tpdo-after --duration --duration-s --summary --trace --spindle-stopped --depth-ramp-mm --ramp-s --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --iface)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --realtime-priority)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --seed)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --silent-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --stale-counter-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --bus-off-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --emcy-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --heartbeat-loss-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --enobufs-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --enobufs-iface)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --sensor-fault-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --spoof-tpdo-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --foreign-sync-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --nmt-reset-amplifier-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --probe-drift-ppm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --probe-clock-stop-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duplicate-tpdo-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --early-tpdo-after)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --summary)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --trace)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --depth-ramp-mm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --ramp-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__check)
            opts="-c -h -V --config --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__commission)
            opts="-c -h -V --config --out --axis --amplitude-n --duration --duration-s --spindle-stopped --passive-record --sim-fault --closed-loop --json --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --out)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --axis)
                    COMPREPLY=($(compgen -W "radial tangential both" -- "${cur}"))
                    return 0
                    ;;
                --amplitude-n)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --passive-record)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --sim-fault)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__config__subcmd__template)
            opts="-h -V --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__dare)
            opts="-h -V --input --json --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --input)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__design)
            opts="-c -h -V --config --json --allow-fragile --plot --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --plot)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__disturbance__subcmd__fit)
            opts="-c -h -V --config --record --axis --column --max-modes --min-prominence-db --min-damping --bias-drift-n-per-sqrt-s --out --plot --json --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --record)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --axis)
                    COMPREPLY=($(compgen -W "radial tangential" -- "${cur}"))
                    return 0
                    ;;
                --column)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --max-modes)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --min-prominence-db)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --min-damping)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --bias-drift-n-per-sqrt-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --out)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --plot)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__experiment)
            opts="-h -V --out --duration --duration-s --sample-rate-hz --seed --noise --excitation --amplitude-m --band-low-hz --band-high-hz --spindle-rpm --depth-mm --feed-mm --kc11-n-per-mm2 --mc --overlap --mass-kg --stiffness-n-per-m --damping-kg-per-s --force-feedback --oversample --warmup-s --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --out)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --sample-rate-hz)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --seed)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --noise)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --excitation)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --amplitude-m)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --band-low-hz)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --band-high-hz)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --spindle-rpm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --depth-mm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --feed-mm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --kc11-n-per-mm2)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --mc)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --overlap)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --mass-kg)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --stiffness-n-per-m)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --damping-kg-per-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --oversample)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --warmup-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__gateway)
            opts="-c -h -V --config --endpoint --state-dir --pki-dir --users-file --lobes-report --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --endpoint)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --state-dir)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --pki-dir)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --users-file)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --lobes-report)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__gateway__subcmd__user)
            opts="-h -V --help --version add"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__gateway__subcmd__user__subcmd__add)
            opts="-c -h -V --role --users-file --config --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 3 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --role)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --users-file)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__generate__subcmd__docs)
            opts="-h -V --out --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --out)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__identify)
            opts="-h -V --data --model --na --nb --nk --input-lags --units --degree --states --pem --validation-fraction --max-iterations --seed --no-compare --out --compare-csv --plot --json --quiet --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --data)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --model)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --na)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --nb)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --nk)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --input-lags)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --units)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --degree)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --states)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --validation-fraction)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --max-iterations)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --seed)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --out)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --compare-csv)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --plot)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__lobes)
            opts="-c -h -V --config --truth --frf --overlap --speeds-rpm --points --screen --time-domain --check-speeds-rpm --detection --ramp-s --lead-in-s --false-alarms-s --quiet-speeds-rpm --seed --detector-speed-error --episodes --json --out --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --frf)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --overlap)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --speeds-rpm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --points)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --check-speeds-rpm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --ramp-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --lead-in-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --false-alarms-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --quiet-speeds-rpm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --seed)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --detector-speed-error)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --episodes)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --out)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__microhardness)
            opts="-c -h -V --config --diameter-mm --feed-mm --depth-mm --samples-per-rev --correlation --correlation-length-um --sigma-hv --mean-hv --static-force-n --spindle-rpm --json --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --diameter-mm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --feed-mm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --depth-mm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --samples-per-rev)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --correlation)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --correlation-length-um)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --sigma-hv)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --mean-hv)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --static-force-n)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --spindle-rpm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__monitor)
            opts="-c -h -V --service --config --csv --json --count --timeout-s --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --service)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --csv)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --count)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --timeout-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__plan)
            opts="-c -h -V --config --json --step-hz --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --step-hz)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__run)
            opts="-c -h -V --config --duration --duration-s --summary --sim-fault --passive --depth-ramp-mm --lead-in-s --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --summary)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --sim-fault)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --depth-ramp-mm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --lead-in-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
        lathe__subcmd__avc__subcmd__simulate)
            opts="-c -h -V --config --duration --duration-s --seed --out --truth --json --spindle-speed-rpm --depth-of-cut-mm --depth-ramp-mm --lead-in-s --overlap --help --version"
            if [[ ${cur} == -* || ${COMP_CWORD} -eq 2 ]] ; then
                COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
                return 0
            fi
            case "${prev}" in
                --config)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                -c)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --duration)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --seed)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --out)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --truth)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --spindle-speed-rpm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --depth-of-cut-mm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --depth-ramp-mm)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --lead-in-s)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                --overlap)
                    COMPREPLY=($(compgen -f "${cur}"))
                    return 0
                    ;;
                *)
                    COMPREPLY=()
                    ;;
            esac
            COMPREPLY=( $(compgen -W "${opts}" -- "${cur}") )
            return 0
            ;;
    esac
}

if [[ "${BASH_VERSINFO[0]}" -eq 4 && "${BASH_VERSINFO[1]}" -ge 4 || "${BASH_VERSINFO[0]}" -gt 4 ]]; then
    complete -F _lathe__avc -o nosort -o bashdefault -o default lathe-avc
else
    complete -F _lathe__avc -o bashdefault -o default lathe-avc
fi
